"""The continuous engine: the hybrid arc integrated with the guards located exactly
(docs/engines.md, "`continuous`: the hybrid arc of record")."""
