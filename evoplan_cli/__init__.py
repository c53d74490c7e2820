"""evoplan: evolvable motion planning for robot arms carrying payloads of unknown mass."""

__version__ = "0.1.0"
