"""Loading untrusted .ckpt files: only the allow-listed globals, never code, clear errors."""

from __future__ import annotations

import collections
import os
import pickle
import pickletools
import zipfile

import pytest
import torch

from core.errors import CheckpointError
from policies.umi_diffusion.checkpoint import load_torch_zip, open_torch_zip, read_checkpoint
from policies.umi_diffusion.convert import slim
from policies.umi_diffusion.fixtures import fixture_spec, fixture_state_dicts, write_fixture_checkpoint
from policies.umi_diffusion.safe_pickle import allowed_globals

#: what facts §8 says a UMI checkpoint's pickle needs (module, name)
FACTS_GLOBALS_MODULES = {"omegaconf.dictconfig", "omegaconf.listconfig", "omegaconf.base", "omegaconf.nodes",
                         "dill._dill", "typing", "collections", "_codecs", "torch._utils", "torch"}  # fmt: skip


class RunsShell:
    """Pickles to ``os.system(command)``: the classic code-execution payload."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return (os.system, (self.command,))


def _globals_of(data: bytes) -> set[str]:
    return {arg for op, arg, _ in pickletools.genops(data) if op.name in ("GLOBAL", "STACK_GLOBAL")}


def _data_pkl(path) -> bytes:
    with zipfile.ZipFile(path) as zf:
        return zf.read(next(n for n in zf.namelist() if n.endswith("/data.pkl")))


def _raw_torch_zip(path, data_pkl: bytes) -> None:
    """A torch-style zip holding only ``archive/data.pkl`` (uncompressed)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as zf:
        zf.writestr("archive/data.pkl", data_pkl)
        zf.writestr("archive/byteorder", "little")


def test_fixture_pickle_uses_exactly_the_umi_globals(tiny_ckpt):
    found = _globals_of(_data_pkl(tiny_ckpt))
    assert "dill._dill _load_type" in found  # the fixture is pickled the way dill does it
    assert {g.split(" ")[0] for g in found} <= FACTS_GLOBALS_MODULES
    assert all(tuple(g.split(" ")) in allowed_globals() for g in found)


def test_code_execution_payload_is_refused_and_never_runs(tmp_path):
    sentinel = tmp_path / "pwned"
    path = write_fixture_checkpoint(tmp_path / "evil.ckpt", extra_payload={"x": RunsShell(f"touch {sentinel}")})
    # the payload is live: the pickle really calls os.system
    assert any(g.endswith(" system") for g in _globals_of(_data_pkl(path)))
    with pytest.raises(CheckpointError, match=r"forbidden global '(posix|nt|os)\.system'"):
        read_checkpoint(path)
    assert not sentinel.exists()


@pytest.mark.parametrize(
    "module,name",
    [("builtins", "eval"), ("builtins", "exec"), ("builtins", "getattr"), ("subprocess", "Popen"),
     ("torch", "load"), ("omegaconf", "OmegaConf"), ("collections", "OrderedDict.fromkeys"), ("dill._dill", "loads")],
)  # fmt: skip
def test_any_other_global_is_refused_by_name(tmp_path, module, name):
    data = b"\x80\x02c" + f"{module}\n{name}\n".encode() + b"X\x01\x00\x00\x001\x85R."
    _raw_torch_zip(tmp_path / "g.ckpt", data)
    with pytest.raises(CheckpointError, match=f"forbidden global '{module}.{name}'"):
        load_torch_zip(tmp_path / "g.ckpt")


def test_pickles_payload_is_ignored_not_unpickled(tmp_path):
    sentinel = tmp_path / "pwned"
    evil_bytes = pickle.dumps(RunsShell(f"touch {sentinel}"))
    path = write_fixture_checkpoint(tmp_path / "p.ckpt", pickles={"global_step": evil_bytes})
    ckpt = read_checkpoint(path)
    assert ckpt.pickle_keys == ["global_step"]
    assert not sentinel.exists()


def test_slim_copies_the_pickles_as_bytes_without_unpickling_them(tmp_path):
    sentinel = tmp_path / "pwned"
    evil_bytes = pickle.dumps(RunsShell(f"touch {sentinel}"))
    path = write_fixture_checkpoint(tmp_path / "p.ckpt", pickles={"global_step": evil_bytes, "epoch": b"\x80\x02K\x07."})
    out = read_checkpoint(slim(path, tmp_path / "slim.ckpt"))
    assert out.pickles == {"global_step": evil_bytes, "epoch": b"\x80\x02K\x07."}
    assert not sentinel.exists()


def test_slim_refuses_pickles_that_are_not_bytes_and_writes_nothing(tmp_path):
    path = write_fixture_checkpoint(tmp_path / "p.ckpt", pickles={"global_step": 3})
    assert read_checkpoint(path).pickles is None  # inference does not need them
    with pytest.raises(CheckpointError, match="'pickles' must map names to bytes"):
        slim(path, tmp_path / "slim.ckpt")
    assert not (tmp_path / "slim.ckpt").exists()


def test_setting_state_on_a_tensor_is_refused(tmp_path):
    """BUILD on a tensor would call Tensor.__setstate__ (re-pointing it, attaching hooks)."""
    storage = torch.arange(4, dtype=torch.float32).untyped_storage()

    class StatefulTensor:
        def __reduce__(self):
            typed = torch.storage.TypedStorage(wrap_storage=storage, dtype=torch.float32, _internal=True)
            args = (typed, 0, (4,), (1,), False, collections.OrderedDict())
            return (torch._utils._rebuild_tensor_v2, args, (False, None, collections.OrderedDict()))

    torch.save({"t": StatefulTensor()}, tmp_path / "s.ckpt")
    with pytest.raises(CheckpointError, match="sets the state of a Tensor"):
        load_torch_zip(tmp_path / "s.ckpt")


def test_dill_load_type_only_returns_plain_builtin_types(tmp_path):
    data = b"\x80\x02cdill._dill\n_load_type\nX\x04\x00\x00\x00type\x85R."
    _raw_torch_zip(tmp_path / "t.ckpt", data)
    with pytest.raises(CheckpointError, match="builtin type 'type'"):
        load_torch_zip(tmp_path / "t.ckpt")
    ok = b"\x80\x02cdill._dill\n_load_type\nX\x04\x00\x00\x00dict\x85R."
    _raw_torch_zip(tmp_path / "d.ckpt", ok)
    assert load_torch_zip(tmp_path / "d.ckpt") is dict


def test_codecs_encode_only_decodes_latin1_bytes(tmp_path):
    data = b"\x80\x02c_codecs\nencode\nX\x01\x00\x00\x00aX\x04\x00\x00\x00zlib\x86R."
    _raw_torch_zip(tmp_path / "c.ckpt", data)
    with pytest.raises(CheckpointError, match="only encode\\(str, 'latin1'\\)"):
        load_torch_zip(tmp_path / "c.ckpt")


def test_non_zip_file_is_refused_with_what_was_expected(tmp_path):
    (tmp_path / "a.ckpt").write_bytes(pickle.dumps({"cfg": 1}))
    with pytest.raises(CheckpointError, match=r"not a torch zip checkpoint: it starts with .*expected b'PK\\x03\\x04'"):
        read_checkpoint(tmp_path / "a.ckpt")
    with pytest.raises(CheckpointError, match="does not exist"):
        read_checkpoint(tmp_path / "missing.ckpt")


@pytest.mark.parametrize("keep", [0.5, 0.999])
def test_truncated_file_is_reported_as_truncated(tiny_ckpt, tmp_path, keep):
    data = tiny_ckpt.read_bytes()
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(CheckpointError, match=f"{len(data[: int(len(data) * keep)])} bytes.*truncated"):
        read_checkpoint(cut)


def test_zip_without_torch_records_is_refused(tmp_path):
    with zipfile.ZipFile(tmp_path / "z.ckpt", "w") as zf:
        zf.writestr("readme.txt", "hello")
    with pytest.raises(CheckpointError, match=r"not a torch checkpoint: expected one '<name>/data.pkl'"):
        read_checkpoint(tmp_path / "z.ckpt")


def test_recompressed_archive_is_refused(tiny_ckpt, tmp_path):
    out = tmp_path / "deflated.ckpt"
    with zipfile.ZipFile(tiny_ckpt) as src, zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info.filename))
    with pytest.raises(CheckpointError, match="is compressed"):
        read_checkpoint(out)


def test_a_torch_file_that_is_not_a_workspace_checkpoint(tmp_path):
    torch.save({"weights": torch.zeros(2)}, tmp_path / "w.pt")
    with pytest.raises(CheckpointError, match=r"not a UMI workspace checkpoint: expected a dict with 'cfg'.*\['weights'\]"):
        read_checkpoint(tmp_path / "w.pt")


def test_tensors_are_memory_mapped_views_of_the_file(tiny_ckpt):
    """The storages lie in memory exactly as far apart as their records lie in the file."""
    state_dicts = read_checkpoint(tiny_ckpt).state_dicts
    zf, prefix, offsets, _ = open_torch_zip(tiny_ckpt)
    zf.close()
    ptrs = {t.untyped_storage().data_ptr() for sd in state_dicts.values() for t in sd.values()}
    starts = {start for name, (start, _) in offsets.items() if name.startswith(prefix + "data/")}
    rel_ptrs = {p - min(ptrs) for p in ptrs}
    rel_starts = {s - min(starts) for s in starts}
    assert len(rel_ptrs) > 100
    assert rel_ptrs <= rel_starts


def test_state_dict_selection_follows_use_ema(tmp_path):
    ema = read_checkpoint(write_fixture_checkpoint(tmp_path / "e.ckpt", use_ema=True))
    plain = read_checkpoint(write_fixture_checkpoint(tmp_path / "m.ckpt", use_ema=False))
    assert ema.weights_name() == "ema_model"
    assert plain.weights_name() == "model"
    key = "model.final_conv.1.weight"
    assert not torch.equal(ema.state_dicts["model"][key], ema.state_dicts["ema_model"][key])


def test_loaded_tensors_equal_the_saved_ones(tiny_ckpt):
    saved = fixture_state_dicts(fixture_spec(), seed=3)  # the conftest fixture's seed
    loaded = read_checkpoint(tiny_ckpt).state_dicts
    for name in ("model", "ema_model"):
        assert loaded[name].keys() == saved[name].keys()
        for k, v in saved[name].items():
            assert torch.equal(loaded[name][k], v), (name, k)
