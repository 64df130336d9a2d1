"""The ebdt framework: node API, graphs, cache, scheduler and CLI (no mesh knowledge)."""
