"""The paper's reproduction and the project's documents: the report (``report``, docs/reproduction.md),
the golden tables (``golden``), the generated docs tables (``describe``, ``case_reference``: docs/case_file.md),
issue 22's figures at sea (``sea_acceptance``) and the detectors' ROC curves (``detector_roc``)."""
