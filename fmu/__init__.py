"""The plant model FMU: its variable declaration, C sources and build."""
