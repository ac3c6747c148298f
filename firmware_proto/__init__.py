"""firmware_proto: the tile wire protocol (sans-I/O core) and its Link layer."""
