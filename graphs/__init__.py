"""Ready YAML graphs shipped with ebdt."""
