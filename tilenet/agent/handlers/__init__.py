"""The request handlers, one module per family (enumeration, queries, motion,
neighbours, config, link_test); each is ``handle(ctx, msg, port, now) -> Reply``.
They are collected, keyed by message class, in :data:`tilenet.agent.table.HANDLERS`.
"""
