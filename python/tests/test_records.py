"""voi.compare returns a voi.Records: a list of dicts that pickles and
makes a pandas table; the wrapper keeps the native call's signature and
docstring."""

import inspect
import pickle
import sys

import pytest

import voi
from voi import _voi


@pytest.fixture(scope="module")
def records() -> voi.Records:
    return voi.compare(voi.System.preset("paper"), [0.1, 0.3], policies=["optimal", "voip", "periodic:3"], grid=33)


def test_compare_returns_records_a_list_of_dicts(records: voi.Records) -> None:
    assert type(records) is voi.Records and isinstance(records, list)
    assert "Records" in voi.__all__
    assert len(records) == 6
    assert all(isinstance(r, dict) for r in records)
    assert records == _voi.compare(voi.System.preset("paper"), [0.1, 0.3], policies=["optimal", "voip", "periodic:3"], grid=33)
    assert [r["theta"] for r in records] == [0.1, 0.1, 0.1, 0.3, 0.3, 0.3]


@pytest.mark.parametrize("protocol", range(pickle.HIGHEST_PROTOCOL + 1))
def test_records_pickle(records: voi.Records, protocol: int) -> None:
    back = pickle.loads(pickle.dumps(records, protocol))
    assert type(back) is voi.Records
    assert back == records


def test_to_pandas_is_the_table_of_the_records(records: voi.Records) -> None:
    pd = pytest.importorskip("pandas")
    frame = records.to_pandas()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == list(records[0])
    assert len(frame) == len(records)
    for i, r in enumerate(records):
        for k, v in r.items():
            got = frame[k].iloc[i]
            assert (pd.isna(got) and v is None) or got == v, (k, got, v)


def test_to_pandas_column_types_do_not_depend_on_the_policies() -> None:
    pytest.importorskip("pandas")
    paper = voi.System.preset("paper")
    kinds = [["voip"], ["periodic:3"], ["voip", "periodic:3"], ["optimal", "aoi"]]
    frames = [voi.compare(paper, 0.1, policies=p, grid=17).to_pandas() for p in kinds]
    frames.append(voi.Records().to_pandas())
    types = [dict(f.dtypes) for f in frames]
    assert all(t == types[0] for t in types), types
    assert str(types[0]["period"]) == "Int64" and str(types[0]["gap"]) == "float64"


def test_to_pandas_without_pandas_says_what_to_install(records: voi.Records, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas raises ImportError
    with pytest.raises(ImportError, match="pip install pandas"):
        records.to_pandas()


def test_compare_has_the_native_signature_and_docstring() -> None:
    def params(f: object) -> list[tuple[str, object, object]]:
        return [(p.name, p.kind, p.default) for p in inspect.signature(f).parameters.values()]  # type: ignore[arg-type]

    assert params(voi.compare) == params(_voi.compare)
    assert voi.compare.__doc__ == _voi.compare.__doc__ and voi.compare.__doc__


def test_the_documented_defaults_are_the_librarys() -> None:
    # The text signatures are written out by hand: they must say the
    # library's own defaults.
    for f in (voi.best_period, voi.certify):
        assert inspect.signature(f).parameters["max_period"].default == voi.DEFAULT_MAX_PERIOD, f
    assert inspect.signature(voi.solve).parameters["max_memory"].default == voi.DEFAULT_MAX_MEMORY
