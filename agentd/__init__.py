"""agentd: decentralized navigation for social mini-games."""

__version__ = "0.1.0"
