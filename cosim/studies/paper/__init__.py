"""The paper's reproduction and the project's documents: the report (``reproduction``, docs/reproduction.md),
the golden tables (``golden_tables``), the generated docs tables (``docs_tables``, ``case_reference``: docs/case_file.md),
issue 22's figures at sea (``sea_acceptance``) and the detectors' ROC curves (``detector_roc``)."""
