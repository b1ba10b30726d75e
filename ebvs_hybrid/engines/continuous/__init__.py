"""The continuous engine: the hybrid arc integrated with the guards located exactly
(docs/engines.md, "The continuous engine")."""
