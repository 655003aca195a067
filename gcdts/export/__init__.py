"""Exports of a GCD-TS dataset into other codebases' layouts (``gcdts export``).

``reweaver-reference``: the sample layout the ReWeaver authors' public code reads
(``docs/format.md``, "Export: ReWeaver reference layout").
"""

from gcdts.export.batch import ExportSummary, export_dataset
from gcdts.export.reweaver_reference import LAYOUT as REWEAVER_REFERENCE

LAYOUTS = (REWEAVER_REFERENCE,)

__all__ = ["LAYOUTS", "REWEAVER_REFERENCE", "ExportSummary", "export_dataset"]
