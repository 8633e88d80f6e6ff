"""The sans-I/O controller core: ``step(now, event) -> outputs``, time passed in, no I/O inside."""
