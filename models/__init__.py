"""Model files, found by Drake through package.xml (package name: cardswipe_drake)."""
