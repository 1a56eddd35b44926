"""Comparisons and reports: load result directories, paired route tests, layout/town-blocked paired bootstrap,
breakdown tables and plots (`wzbench compare`)."""
from wzbench.stats.load import ResultSet, align, load_result_dir  # noqa: F401
from wzbench.stats.paired import block_bootstrap, paired_ttest  # noqa: F401
