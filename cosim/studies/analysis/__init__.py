"""What a run shows: the metrics of ``summary.json`` (``metrics``), the detectors' false alarms (``alarms``),
the verdict printed first (``verdict``) and the detectors' ROC data per run and per campaign (``detector_statistics``)."""
