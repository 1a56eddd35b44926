"""`wzbench report RUN... --html OUT`: a static, self-contained HTML report (overview, comparison, route pages
with top-down replays) that opens from file:// with no server and no remote assets."""
from wzbench.site.build import build_site

__all__ = ["build_site"]
