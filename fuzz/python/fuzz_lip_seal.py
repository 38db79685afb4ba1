"""atheris harness of the 'lip_seal' target (fuzz/python/targets.py); run by scripts/fuzz_python.sh."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

if __name__ == "__main__":
    from runner import main

    main("lip_seal")
