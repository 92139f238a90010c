"""Files shipped with the package: the run configs (``runs/``) and the MJCF assets (``assets/mjcf/``).

The wheel maps the repository's top-level ``runs/`` and ``assets/mjcf/`` to the
subpackages ``causalnav._shipped.runs`` and ``causalnav._shipped.mjcf`` (see
``pyproject.toml``); read them through :mod:`causalnav.resources`.
"""
