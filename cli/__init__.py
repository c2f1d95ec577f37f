"""Click commands of fourtex (installed as ``fourtex.cli``)."""
