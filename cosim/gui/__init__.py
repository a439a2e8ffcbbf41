"""A live sumo-gui view of any cosim run (``cosim run --gui``, ``cosim snapshot``)."""

from cosim.gui.display import DisplayError, display
from cosim.gui.view import COLOURS, GuiEngine, GuiOptions, run_gui, snapshot

__all__ = ["COLOURS", "DisplayError", "GuiEngine", "GuiOptions", "display", "run_gui", "snapshot"]
