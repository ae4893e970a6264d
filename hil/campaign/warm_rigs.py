"""A campaign worker's rigs, parsed once: the rig file (or the text the client sent) and each
sweep sample's rig (its values set in the TOML text and validated again) are kept by what
they are made of, so a worker that runs a sample's twenty jobs parses and validates it once.

Setting a sample's values keeps the rig file's comments (tomlkit), which costs ~85 ms a rig
here: more than a 5 s run's own kernels on a sweep of short runs. A rig is read-only once
built, so the runs share it. Kept: the last :data:`KEEP` rigs (a 64-sample sweep's every one).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from pathlib import Path

KEEP = 128
_RIGS: OrderedDict[tuple, object] = OrderedDict()


def _key(run, rig_text: str | None) -> tuple:
    if rig_text is not None:
        made_of = hashlib.sha256(rig_text.encode()).hexdigest()
    else:
        try:
            st = Path(run.rig_path).stat()
            made_of = f"{st.st_mtime_ns}:{st.st_size}"
        except OSError:
            made_of = "missing"  # load_rig says why
    return (str(run.rig_path), made_of, run.overrides)


def campaign_rig(run, rig_text: str | None):
    """The run's rig (:class:`hil.config.rigfile.LoadedRig`): the campaign's rig file, or the
    text the client read (remote workers need no shared file system), with a sweep sample's
    values set in it."""
    key = _key(run, rig_text)
    rig = _RIGS.get(key)
    if rig is None:
        rig = _build(run, rig_text)
        _RIGS[key] = rig
        while len(_RIGS) > KEEP:
            _RIGS.popitem(last=False)
    else:
        _RIGS.move_to_end(key)
    return rig


def _build(run, rig_text: str | None):
    from hil.campaign.sweep import overridden_rig
    from hil.config.rigfile import LoadedRig, RigFile, load_rig
    from hil.config.validation import validate

    if rig_text is None:
        rig = load_rig(run.rig_path)
    else:
        import tomllib

        rig = LoadedRig(
            Path(run.rig_path), validate(RigFile, tomllib.loads(rig_text), run.rig_path), rig_text
        )
    return overridden_rig(rig, run.overrides) if run.overrides else rig
