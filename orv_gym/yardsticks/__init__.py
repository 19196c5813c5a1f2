"""Yardsticks for learned control: the per-task k_th table, the per-task bound, normalized scores."""
