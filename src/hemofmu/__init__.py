"""hemofmu: the circulation of Siewnicka, Fajdek and Janiszowski (2011) as one CasADi DAE."""

__version__ = "0.1.0"
