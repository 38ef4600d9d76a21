"""Operator reports that scripts and tests can read back.

Blender prints ``Operator.report`` messages to the console in background mode and raises
``RuntimeError`` for ERROR reports when an operator is called from Python, but it keeps no
record a script can inspect afterwards. ``LAST_REPORTS`` holds the reports of the most recent
Visibility operator run as ``(level, message)`` pairs, newest last; the panel shows the last one.
"""

import sys
import traceback

from .. import core

LAST_REPORTS: list[tuple[str, str]] = []


def begin() -> None:
    """Forget the reports of the previous operator run."""
    LAST_REPORTS.clear()


def report(operator, level: str, message: str) -> None:
    """``operator.report({level}, message)`` and remember it. level: 'INFO'|'WARNING'|'ERROR'."""
    LAST_REPORTS.append((level, message))
    operator.report({level}, message)


def last_message() -> str:
    return LAST_REPORTS[-1][1] if LAST_REPORTS else ""


def report_all(operator, messages, limit: int = 8) -> None:
    """Report (level, text) pairs; beyond ``limit`` one line says how many more were printed."""
    for level, text in messages[:limit]:
        report(operator, level, text)
    rest = messages[limit:]
    if rest:
        for level, text in rest:
            print(f"{level}: {text}")
        report(operator, 'WARNING', f"... and {len(rest)} more warnings (printed to the console)")


def failure_text(exc: BaseException) -> str:
    """The one line the user sees for an exception: the core's and scene reader's messages as
    they are; anything else (a bug) with its type, its traceback going to the console only."""
    if isinstance(exc, core.VisibilityError):
        return str(exc)
    traceback.print_exc(file=sys.stderr)
    return f"Visibility Skeleton failed ({type(exc).__name__}): {exc}"


class ModalProgress:
    """Progress bar, status line and timer of a modal operator; ``status_label`` names it."""

    status_label = "Visibility"

    @staticmethod
    def _run_with_progress(context, job) -> None:
        """Run ``job.run(progress)`` at once (headless, or ``execute``) under Blender's
        progress bar; the callback returns True (go on)."""
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        try:
            job.run(progress=lambda f: wm.progress_update(int(1000 * f)) or True)
        finally:
            wm.progress_end()

    def _begin_modal(self, context, interval: float) -> None:
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        self._timer = wm.event_timer_add(interval, window=context.window)
        wm.modal_handler_add(self)
        self._status(context, "starting")

    def _status(self, context, text):
        if context.workspace is not None:
            context.workspace.status_text_set(
                None if text is None else f"{self.status_label}: {text} — Esc to cancel")

    def _stop(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        self._status(context, None)
