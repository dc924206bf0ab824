"""The front end: grammar, parser, syntax nodes, checker, checked model, formatter."""
