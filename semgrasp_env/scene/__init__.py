"""Scene building blocks shared by the lift environments (table, ...)."""

from __future__ import annotations

from semgrasp_env.scene.table import TABLE_FRICTION, add_table

__all__ = ["TABLE_FRICTION", "add_table"]
