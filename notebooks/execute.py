"""Run every notebook here top to bottom at full size and store its outputs in the file.

``python notebooks/execute.py [NAME ...]`` (needs the ``notebooks`` extra: nbclient, ipykernel).
The committed notebooks hold the outputs of this command; ``tests/test_notebooks.py`` runs them in
their quick mode and checks that the stored outputs are complete.
"""

import pathlib
import sys
import time

import nbformat
from nbclient import NotebookClient

HERE = pathlib.Path(__file__).resolve().parent


def main(names) -> int:
    paths = [HERE / f"{n}.ipynb" for n in names] if names else sorted(HERE.glob("*.ipynb"))
    for path in paths:
        t = time.perf_counter()
        nb = nbformat.read(path, as_version=4)
        client = NotebookClient(nb, timeout=3600, kernel_name="python3",
                                resources={"metadata": {"path": str(HERE)}})
        client.execute()
        nbformat.write(nb, path)
        print(f"{path.name}: executed in {time.perf_counter() - t:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
