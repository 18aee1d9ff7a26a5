"""keyclone.report: what a person looks at -- figures (``figures``: Figures 3, 4/7 and 12;
``keypose_plots``: 9-11; ``dedupe_plots``), the side-by-side MP4 (``video``) and the self-contained
``report.html`` (``html``). It reads results and never changes a library or moves a robot."""
