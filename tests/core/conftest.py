"""Options of the core tests: the length of the reader fuzzer's run."""


def pytest_addoption(parser):
    group = parser.getgroup("fuzz", "mesh reader fuzzer (tests/core/test_fuzz_io.py)")
    group.addoption("--fuzz-count", type=int, default=None,
                    help="number of mutated files to try (default 2500, or $ROUGHNESS_FUZZ_COUNT)")
    group.addoption("--fuzz-seed", type=int, default=None,
                    help="seed of the mutations (default 11, or $ROUGHNESS_FUZZ_SEED)")
