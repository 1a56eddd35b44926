"""Scenario catalogue: layout model, MUTCD recipes, town styles, builder, validator, route XML io."""
from wzbench.scenarios.layout_io import load_layout, save_layout  # noqa: F401
from wzbench.scenarios.routes_xml import load_routes, parse_subset  # noqa: F401
