"""The command line: one thin module per subcommand over the library (pyulog's layout)."""
