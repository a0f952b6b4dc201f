"""Finite-state task representation with semantic splitting, transition classifiers and exemplar choice (Niekum 2013 Ch. 5.2-5.3)."""
