"""Stage 8, the paper: its runs, panels, claims and report; worked examples."""
