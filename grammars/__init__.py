"""The .mpnet grammar, shipped as package data of `amp_dsl.grammars`."""
