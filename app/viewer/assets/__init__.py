"""The viewer's page assets (package data, inlined into every page): ``page.html`` (the
template), ``viewer.css`` and ``viewer.js``."""
