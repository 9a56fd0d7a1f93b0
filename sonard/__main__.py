from sonard.cli import entry

entry()
