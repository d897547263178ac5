from pathlib import Path


def write_report(out_dir: Path) -> Path:
    return out_dir / "report.html"
