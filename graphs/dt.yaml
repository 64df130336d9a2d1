# Plain deformation transfer (Sumner & Popovic 2004): the baseline.
include: base.yaml
