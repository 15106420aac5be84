"""Storage: the transition schema, the online and demo buffers as sharded Arrow tables, their IPC shards.

Knows no training (no torch, no model); imports core only."""
