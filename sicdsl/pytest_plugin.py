"""pytest plugin: collects the `test` blocks of .sic spec files (filled in by sicdsl.spectest)."""
