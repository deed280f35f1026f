"""``python -m hammerstudy``: see :mod:`hammerstudy.app.main`."""

from hammerstudy.app.main import main

if __name__ == "__main__":
    main()
