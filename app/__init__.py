"""The mesh application on top of the runner: ``ebdt transfer``, ``ebdt demo`` and the
data-folder default. It reaches the runner through entry points (``pyproject.toml``)."""
