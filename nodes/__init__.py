"""The algorithms of ebdt, one module per stage; importing a module registers its nodes."""
