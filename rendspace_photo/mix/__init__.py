"""Live light mixer (``rendspace mix``): a local web page that relights a space as you move lights.

The page mixes a preview pyramid of the basis (:mod:`.pyramid`) at the screen's resolution,
either on the server with the exact numba kernel or in the browser with WebGL2, chosen by
measurement; **Save look** and **Export** go through the same library code as
``rendspace relight``. See ``docs/mixer.md``.
"""
from __future__ import annotations

from .session import MixSession

__all__ = ["MixSession", "open_session", "serve"]


def open_session(space_path, *, look_path=None, folder=".", site=None) -> MixSession:
    """Load a space (and a look or FIT.json) and build its mixing session.

    Parameters
    ----------
    space_path : path-like
        A rendering space (``.exr``). Read whole when its basis takes at most half the memory
        budget (level-0 views come from memory); a larger one stays in the file, its preview
        levels built from streamed row blocks and its level-0 views read on demand.
    look_path : path-like, optional
        The look the page starts with.
    folder : path-like, optional
        Where Save and Export may write (default: the current folder).
    site : dict, optional
        ``latitude``, ``longitude``, ``elevation`` for the daylight controls.
    """
    from ..io.store import load_space
    from ..relight.look import parse_look, read_look_file

    look = meta = None
    if look_path is not None:       # read once: the look, and what the mixer saved with it
        raw = read_look_file(look_path)
        look = parse_look(raw, source=f"look file {str(look_path)!r}")
        meta = raw.get("mixer")
    space = load_space(space_path)
    from ..budget import current_budget

    if space.compressed is None and 2 * space.nbytes() <= current_budget():
        # fits easily: level-0 views from memory (a compressed space keeps its components)
        space.images
    return MixSession(space, path=space_path, folder=folder, look=look, site=site,
                      look_mixer=meta if isinstance(meta, dict) else None)


def serve(session: MixSession, *, host: str = "127.0.0.1", port: int = 0, on_ready=None,
          log=None) -> None:
    """Serve ``session`` until interrupted (Ctrl-C) or :meth:`MixServer.shutdown`.

    Parameters
    ----------
    session : MixSession
    host : str, optional
        Bind address (loopback by default).
    port : int, optional
        0 picks a free port.
    on_ready : callable, optional
        Called with the server (its ``url``) once it accepts connections.
    log : callable, optional
        Receives the server's log lines (default: stderr).
    """
    from ..errors import InputError
    from .server import MixServer

    try:
        server = MixServer(session, host=host, port=port, log=log)
    except OSError as exc:   # in use, not this machine's address, a privileged port
        raise InputError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    try:
        if on_ready is not None:
            on_ready(server)
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
