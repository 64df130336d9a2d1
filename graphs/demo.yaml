nodes: {}
