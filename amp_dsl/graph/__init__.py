"""The net as a networkx graph and its renderings."""
