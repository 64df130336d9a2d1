"""The algorithms of ebdt, one package per stage; importing a package registers its nodes.

A stage's package is named like the stage (``blend.polar_exp`` lives in
``nodes/blend/polar_exp.py``): its ``__init__`` declares the stage's contract
(``ebdt.runner.stages.stage``) and imports one module per variant; ``checks`` holds the
invariants every variant must pass (``ebdt.runner.stages.check_stage``), on the small
cases of ``cases``. ``types`` and ``geometry`` are shared by all stages.
"""

from ebdt.nodes import codecs  # noqa: F401,E402  (the cache's codecs of the domain types)
