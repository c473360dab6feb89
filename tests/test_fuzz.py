"""Property-based fuzzing of the config parser and the MCAP and CSV readers (issue 7, item 5).

Each property: on any input, the code under test succeeds (and the result is valid) or raises
one of the project's errors naming the file or field; anything else is a failure. The targets
(strategies and checks) live in tests/fuzz_inputs.py; bench/fuzz.py runs them much longer:

    python bench/fuzz.py --examples 5000
"""

from __future__ import annotations

import pytest
from fuzz_inputs import TARGETS, importer_readers, target_strategy
from hypothesis import HealthCheck, given, settings

from gearcm.pipelines.config import parse_config
from gearcm.pipelines.errors import ConfigError

# Fast enough for every run of the suite: ~150 examples per target, no example database so
# that a run is reproducible from the seed hypothesis prints on failure.
FAST = settings(
    max_examples=150,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture],
)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _property(name: str):
    def test(workdir):
        _, check = TARGETS[name]

        @FAST
        @given(target_strategy(name, workdir))
        def run(example):
            check(example, workdir)

        run()

    test.__name__ = f"test_fuzz_{name.replace('-', '_')}"
    return test


test_fuzz_config_mapping = _property("config-mapping")
test_fuzz_config_toml_text = _property("config-toml-text")
test_fuzz_mcap_mutations = _property("mcap-mutations")
test_fuzz_mcap_channel_metadata = _property("mcap-channel-metadata")
test_fuzz_torque_csv_text = _property("torque-csv-text")


@pytest.mark.skipif(not importer_readers()[1], reason="gearcm.pipelines.formats.recordings has no read_* function")
def test_fuzz_importers_text(workdir):
    _property("importers-text")(workdir)


# Found by the config fuzzer: values that validate but cannot be run. Each is a plain example
# that flips when the proposed config.py fix lands (report of issue 7).


def test_a_plan_too_large_to_build_is_refused():
    # 10**9 realisations validate, then `config validate` tries to build 2e9 recording jobs.
    with pytest.raises(ConfigError, match="simulate.realisations"):
        parse_config({"simulate": {"realisations": 10**9}})


def test_non_finite_values_do_not_validate():
    with pytest.raises(ConfigError, match="simulate.sensor.snr_db"):
        parse_config({"simulate": {"sensor": {"snr_db": float("nan")}}})
