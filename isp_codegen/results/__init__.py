"""What a run gives and how it is shown: figures of merit (``metrics``), the run health
check (``health``), requirements (``requirements``), the record a run can be re-run
from (``record``), the HTML report (``report``), plots (``plots``) and text tables
(``tables``).
"""
