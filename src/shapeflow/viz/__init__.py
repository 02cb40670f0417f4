"""Stage 7, figures, movies and the HTML viewer."""
