# Example-based displacement blending (Pyun et al. 2003): the baseline of Chu & Lin 2009.
include: ebdt.yaml
nodes:
  blend: {node: blend.displacement}
