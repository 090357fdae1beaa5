"""Every command of the CLI given bad input: one line naming what is wrong, the README's exit
code (2 usage or bad input, 3 harness or database), no traceback, and nothing created.

The commands are enumerated from the click group, so a new command fails
``test_every_command_has_bad_inputs`` until it has rows in :data:`BAD_INPUTS`. Rows run
in-process through click's CliRunner; a few through ``python -m pedictl`` show that the real
entry point prints no traceback either. No row runs a trial: each fails before any world is
stepped (ids that do not exist, bad files, bad options).
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner

from factories import fill_store
from pedictl.cli.main import cli
from pedictl.store.writer import Store

USAGE, HARNESS = 2, 3

# command -> [(arguments, exit code, text the one error line contains)]. Arguments are run in
# the workspace of ``workspace()``: r.db holds three runs (trials 1..5), see its files there.
BAD_INPUTS: dict[str, list[tuple[str, int, str]]] = {
    "run": [
        ("nope --db n.db", USAGE, "'nope' is not a case"),
        ("'' --db n.db", USAGE, "'' is not a case"),
        ("hop-level --trials abc --db n.db", USAGE, "'--trials'"),
        ("hop-level --trials -3 --db n.db", USAGE, "-3 is not in the range"),
        ("hop-level --seed nan --db n.db", USAGE, "'--seed'"),
        ("hop-level --max-time nan --db n.db", USAGE, "nan is not in the range"),
        ("hop-level --max-time inf --db n.db", USAGE, "inf is not in the range"),
        ("hop-level --max-time '' --db n.db", USAGE, "'' is not a number"),
        ("hop-level --min-success -0.5 --db n.db", USAGE, "'--min-success'"),
        ("hop-level --set novalue --db n.db", USAGE, "'novalue' is not KEY=VALUE"),
        ("hop-level --set =3 --db n.db", USAGE, "'=3' is not KEY=VALUE"),
        ("hop-level --set nope=1 --db n.db", USAGE, "has no parameter 'nope'"),
        ("hop-level --set ground_friction=nan --db n.db", USAGE, "ground_friction = nan is out of range"),
        ("hop-level --set ground_friction=-1 --db n.db", USAGE, "ground_friction = -1.0 is out of range"),
        ("hop-level --set ground_friction=abc --db n.db", USAGE, "ground_friction='abc' is not a valid float"),
        ("hop-level --set ground_friction=1e400 --db n.db", USAGE, "ground_friction = inf"),
        ("mount-cart --set object= --db n.db", USAGE, "object: empty"),
        ("mount-cart --set object=nope --db n.db", USAGE, "nope: no such file"),
        ("mount-cart --object-file missing.toml --db n.db", USAGE, "missing.toml: no such file"),
        ("mount-cart --object-file d --db n.db", USAGE, "'d' is a directory"),
        ("mount-cart --object-file notes.txt --db n.db", USAGE, "notes.txt: TOML syntax error"),
        ("mount-cart --object-file banana.toml --db n.db", USAGE, "banana.toml: unknown kind 'banana'"),
        ("mount-cart --object-file latin1.toml --db n.db", USAGE, "latin1.toml: cannot read"),
        ("mount-cart --object-file '' --db n.db", USAGE, "object: empty"),
        ("mount-cart --object-file banana.toml --set object=stool --db n.db", USAGE, "both name the object"),
        ("hop-level --object-file banana.toml --db n.db", USAGE, "hop-level takes no --object-file"),
        ("hop-level --randomize --db n.db", USAGE, "hop-level has no object to randomize"),
        ("hop-level --backend nope --db n.db", USAGE, "'nope' is not a backend"),
        ("hop-level --backend '' --db n.db", USAGE, "'' is not a backend"),
        ("hop-level --backend hardware --db n.db", USAGE, "needs --robot udp://HOST:PORT"),
        ("hop-level --backend hardware --robot nope --yes --db n.db", USAGE, "must look like udp://HOST:PORT"),
        ("hop-level --backend hardware --robot tcp://127.0.0.1:1 --yes --db n.db", USAGE, "udp://HOST:PORT"),
        ("hop-level --backend hardware --robot '' --yes --db n.db", USAGE, "udp://HOST:PORT"),
        ("hop-level --backend hardware --robot udp://127.0.0.1:99999 --yes --db n.db", USAGE, "Port out of range"),
        ("hop-level --backend hardware --robot udp://127.0.0.1:nan --yes --db n.db", USAGE, "'--robot'"),
        ("hop-level --backend hardware --robot udp://127.0.0.1:15999 --db n.db", USAGE, "pass --yes"),
        ("hop-level --backend hardware --robot udp://no-such-host.invalid:1 --yes --db n.db", HARNESS,
         "robot host 'no-such-host.invalid' cannot be resolved"),
        ("hop-level --robot udp://127.0.0.1:1 --db n.db", USAGE, "only with --backend hardware"),
        ("hop-level --yes --db n.db", USAGE, "only with --backend hardware"),
        ("--campaign missing.toml --db n.db", USAGE, "missing.toml: no such campaign file"),
        ("--campaign d --db n.db", USAGE, "'d' is a directory"),
        ("--campaign '' --db n.db", USAGE, "--campaign ''"),
        ("--campaign empty.toml --db n.db", USAGE, "empty.toml: no [[cells]]"),
        ("--campaign /dev/null --db n.db", USAGE, "/dev/null: no [[cells]]"),
        ("--campaign syntax.toml --db n.db", USAGE, "syntax.toml: TOML syntax error"),
        ("--campaign cells5.toml --db n.db", USAGE, "cells5.toml"),
        ("--campaign casetype.toml --db n.db", USAGE, "casetype.toml: cells[0]"),
        ("--campaign nocase.toml --db n.db", USAGE, "nocase.toml: unknown case 'nope'"),
        ("--campaign latin1.toml --db n.db", USAGE, "latin1.toml: cannot read"),
        ("--campaign nocase.toml --trials 3 --db n.db", USAGE, "defines its own cases"),
        ("--resume 99 --db r.db", USAGE, "no run with id 99 in r.db"),
        ("--resume 0 --db r.db", USAGE, "0 is not a valid id"),
        ("--resume abc --db r.db", USAGE, "'abc' is not an integer id"),
        ("--resume 1 --db missing.db", HARNESS, "missing.db: no such database file"),
        ("--resume 1 --db notes.txt", HARNESS, "notes.txt is not a pedictl database"),
        ("--resume 1 hop-level --db r.db", USAGE, "--resume takes the run's own case"),
        ("--resume 1 --seed 3 --db r.db", USAGE, "--resume takes the run's own case"),
        ("--resume 1 --robot udp://127.0.0.1:1 --db r.db", USAGE, "--resume takes the run's own case"),
        ("--resume 1 --gui --db r.db", USAGE, "--resume takes the run's own case"),
        ("--campaign hw.toml --db n.db", USAGE, "hw.toml runs on the hardware backend: give --robot"),
        ("--campaign hw.toml --robot nope --yes --db n.db", USAGE, "must look like udp://HOST:PORT"),
        ("--campaign hw.toml --robot udp://no-such-host.invalid:1 --yes --db n.db", HARNESS,
         "robot host 'no-such-host.invalid' cannot be resolved"),
        ("--campaign mixed.toml --robot udp://127.0.0.1:1 --yes --db n.db", USAGE,
         "the hardware backend cannot share a campaign with pybullet"),
        ("hop-level --db ''", USAGE, "in-memory database"),
        ("hop-level --db :memory:", USAGE, "in-memory database"),
        ("hop-level --db sqlite://", USAGE, "in-memory database"),
        ("hop-level --db foo://x", USAGE, "unknown kind of database 'foo'"),
        ("hop-level --db postgresql://[::1/x", USAGE, "is not a database URL"),
        ("hop-level --db mysql://u@h/x", HARNESS, "driver 'MySQLdb' is not installed"),
        ("hop-level --db d", HARNESS, "d is not a pedictl database (it is a directory)"),
        ("hop-level --db notes.txt", HARNESS, "notes.txt is not a pedictl database"),
        ("hop-level --db fifo", HARNESS, "fifo is not a pedictl database (not a regular file)"),
        ("hop-level --db /nonexistent/t.db", HARNESS, "directory /nonexistent does not exist"),
        ("hop-level --jobs 0 --db n.db", USAGE, "0 is not in the range"),
        ("hop-level --executor nope --db n.db", USAGE, "'nope' is not one of"),
        ("hop-level --executor dask --db n.db", USAGE, "--executor dask needs --scheduler"),
        ("hop-level --scheduler tcp://127.0.0.1:1 --db n.db", USAGE, "--scheduler goes with --executor dask"),
    ],
    "trials": [
        ("--db missing.db", HARNESS, "missing.db: no such database file"),
        ("--db d", HARNESS, "d is not a pedictl database (it is a directory)"),
        ("--db notes.txt", HARNESS, "notes.txt is not a pedictl database (not an SQLite file)"),
        ("--db empty.toml", HARNESS, "empty.toml is not a pedictl database (empty file)"),
        ("--db fifo", HARNESS, "fifo is not a pedictl database (not a regular file)"),
        ("--db ''", USAGE, "--db '' is an in-memory database, which holds no trials"),
        ("--db :memory:", USAGE, "in-memory database"),
        ("--db sqlite://", USAGE, "in-memory database"),
        ("--db file:zz.db", HARNESS, "file:zz.db: no such database file"),
        ("--db foo://x", USAGE, "unknown kind of database 'foo'"),
        ("--db r.db --run 99", USAGE, "no run with id 99 in r.db"),
        ("--db r.db --run 0", USAGE, "0 is not a valid id"),
        ("--db r.db --limit 0", USAGE, "0 is not in the range"),
        ("--db r.db --limit abc", USAGE, "'--limit'"),
        ("--db r.db --outcome nope", USAGE, "'nope' is not one of"),
    ],
    "show": [
        ("--db r.db", USAGE, "Missing argument 'TRIAL'"),
        ("99 --db r.db", USAGE, "no trial with id 99 in r.db"),
        ("0 --db r.db", USAGE, "0 is not a valid id"),
        ("abc --db r.db", USAGE, "'abc' is not an integer id"),
        ("nan --db r.db", USAGE, "'nan' is not an integer id"),
        ("9223372036854775808 --db r.db", USAGE, "is not a valid id"),
        ("1 --db missing.db", HARNESS, "missing.db: no such database file"),
        ("1 --db d", HARNESS, "it is a directory"),
        ("1 --db ''", USAGE, "in-memory database"),
    ],
    "runs": [
        ("--db missing.db", HARNESS, "missing.db: no such database file"),
        ("--db notes.txt", HARNESS, "not an SQLite file"),
        ("--db sqlite:///:memory:", USAGE, "in-memory database"),
        ("--db r.db --status nope", USAGE, "'nope' is not one of"),
        ("--db r.db --limit -1", USAGE, "-1 is not in the range"),
    ],
    "report": [
        ("--db missing.db", HARNESS, "missing.db: no such database file"),
        ("--db ''", USAGE, "in-memory database"),
        ("--db r.db --run 99", USAGE, "no run with id 99 in r.db"),
        ("--db r.db --min-success nan", USAGE, "nan is not in the range 0 <= x <= 1"),
        ("--db r.db --min-success inf", USAGE, "inf is not in the range"),
        ("--db r.db --min-success 1.5", USAGE, "1.5 is not in the range"),
        ("--db r.db --format nope", USAGE, "'nope' is not one of"),
        ("--db r.db --format md -o d", USAGE, "-o 'd' is a directory"),
        ("--db r.db --format md -o r.db", USAGE, "r.db is the database being read"),
        ("--db r.db --format csv -o other.sqlite", USAGE, "is an SQLite database"),
        ("--db r.db --format html", USAGE, "--format html writes a page of several files; give -o DIR"),
        ("--db r.db --format html -o notes.txt", USAGE, "exists and is not a directory"),
        ("--db r.db --format csv -o /nonexistent/x.csv", HARNESS, "directory '/nonexistent' does not exist"),
        ("--db r.db --by case", USAGE, "--by groups the rows of --format"),
        ("--db r.db --by nope --format csv", USAGE, "'nope' is not one of"),
        ("--db r.db -o x.md", USAGE, "-o writes the output of --format"),
        ("--db r.db --json --format csv", USAGE, "two outputs; give one"),
    ],
    "export": [
        ("--db r.db", USAGE, "name one TRIAL"),
        ("99 --db r.db", USAGE, "no trial with id 99 in r.db"),
        ("abc --db r.db", USAGE, "'abc' is not an integer id"),
        ("1 2 --db r.db", USAGE, "CSV exports one trial at a time"),
        ("1 --db r.db -o d", USAGE, "-o 'd' is a directory; CSV writes one file"),
        ("1 --db r.db -o r.db", USAGE, "r.db is the database being read"),
        ("1 --db r.db -o other.sqlite", USAGE, "other.sqlite is an SQLite database"),
        ("1 --db r.db -o ''", USAGE, "-o '': give a file name"),
        ("1 --db r.db -o x.mcap", USAGE, "ends in .mcap but the format is csv"),
        ("1 --db r.db -o /nonexistent/x.csv", HARNESS, "cannot write /nonexistent/x.csv"),
        ("1 --db r.db --format nope", USAGE, "'nope' is not one of"),
        ("1 --db r.db --single-file", USAGE, "go with --format mcap"),
        ("1 --db r.db --run 1", USAGE, "go with --format mcap"),
        ("--db r.db --format mcap", USAGE, "name a TRIAL"),
        ("99 --db r.db --format mcap -o x.mcap", USAGE, "no trial with id 99 in r.db"),
        ("--db r.db --format mcap --run 99 -o out", USAGE, "no run with id 99 in r.db"),
        ("1 2 --db r.db --format mcap", USAGE, "2 trials: give -o DIR"),
        ("1 2 --db r.db --format mcap -o notes.txt", USAGE, "-o 'notes.txt' is a file"),
        ("1 --db r.db --format mcap --single-file -o d", USAGE, "-o 'd' is a directory"),
        ("1 --db r.db --format mcap -o other.sqlite", USAGE, "other.sqlite is an SQLite database"),
        ("1 --db r.db --format mcap -o /nonexistent/x.mcap", HARNESS, "cannot write '/nonexistent/x.mcap'"),
        ("1 --db missing.db -o x.csv", HARNESS, "missing.db: no such database file"),
        ("1 --db '' -o x.csv", USAGE, "in-memory database"),
    ],
    "import": [
        ("missing.csv --case hop-level --db n.db", USAGE, "'missing.csv' does not exist"),
        ("'' --case hop-level --db n.db", USAGE, "File '' does not exist"),
        ("d --case hop-level --db n.db", USAGE, "'d' is a directory"),
        ("nomode.csv --case hop-level --db n.db", USAGE, "nomode.csv: line 1, column 3: no 'mode' column"),
        ("binary.csv --case hop-level --db n.db", USAGE, "binary.csv: line 0, column 0: not UTF-8 text"),
        ("empty.toml --case hop-level --db n.db", USAGE, "the file is empty"),
        ("/dev/null --case hop-level --db n.db", USAGE, "/dev/null: line 1, column 1: the file is empty"),
        ("inf.csv --case hop-level --db n.db", USAGE, "inf.csv: line 2"),
        ("nomode.csv --db n.db", USAGE, "Missing option '--case'"),
        ("nomode.csv --case nope --db n.db", USAGE, "unknown case 'nope'"),
        ("nomode.csv --case '' --db n.db", USAGE, "unknown case ''"),
        ("nomode.csv --case hop-level --backend pybullet --db n.db", USAGE, "'pybullet' is a simulator"),
        ("nomode.csv --case hop-level --backend '' --db n.db", USAGE, "--backend"),
        ("nomode.csv --case hop-level --db ''", USAGE, "in-memory database"),
        ("nomode.csv --case hop-level --db d", HARNESS, "d is not a pedictl database"),
        ("nomode.csv --case hop-level --db notes.txt", HARNESS, "notes.txt is not a pedictl database"),
        ("nomode.csv --case hop-level --db foo://x", USAGE, "unknown kind of database 'foo'"),
        ("nomode.csv --case hop-level --db /nonexistent/x.db", HARNESS, "directory /nonexistent does not exist"),
    ],
    "compare": [
        ("--db r.db", USAGE, "give two selections: --a and --b missing"),
        ("--db r.db --a trial=1", USAGE, "--b missing"),
        ("--db r.db --a nope --b trial=2", USAGE, "'nope' is not a trial id"),
        ("--db r.db --a trial=abc --b trial=2", USAGE, "'abc' is not a trial id"),
        ("--db r.db --a run=x --b trial=2", USAGE, "'x' is not a run id"),
        ("--db r.db --a outcome=nope --b trial=2", USAGE, "outcome 'nope' is not one of"),
        ("--db r.db --a nope=1 --b trial=2", USAGE, "unknown selection key 'nope'"),
        ("--db r.db --a backend= --b trial=2", USAGE, "empty value in selection 'backend='"),
        ("--db r.db --a trial=99 --b trial=1", USAGE, "no trial with id 99 in r.db"),
        ("--db r.db --a run=99 --b trial=1", USAGE, "matches no trials"),
        ("--db r.db --a trial=1 --b trial=1", USAGE, "share"),
        ("--db r.db --a trial=1 --b trial=2 --json --md", USAGE, "--json and --md exclude each other"),
        ("--db r.db --a trial=1 --b trial=2 --plot x.txt", USAGE, "use a .png, .pdf or .svg file"),
        ("--db r.db --a trial=1 --b trial=2 --plot d", USAGE, "'d' is a directory"),
        ("--db r.db --a trial=1 --b trial=2 --plot /nonexistent/x.png", HARNESS,
         "directory '/nonexistent' does not exist"),
        ("--db missing.db --a trial=1 --b trial=2", HARNESS, "missing.db: no such database file"),
        ("--db-a r.db --db-b foo://x --a trial=1 --b trial=2", USAGE, "unknown kind of database 'foo'"),
        ("--db '' --a trial=1 --b trial=2", USAGE, "in-memory database"),
    ],
    "plot": [
        ("--db r.db", USAGE, "Missing argument"),
        ("hop-level --db r.db", USAGE, "Missing option '-o'"),
        ("nope -o x.png --db r.db", USAGE, "no trials of case 'nope'"),
        ("'' -o x.png --db r.db", USAGE, "no trials of case ''"),
        ("hop-level -o x.txt --db r.db", USAGE, "unsupported output format '.txt'"),
        ("hop-level -o d --db r.db", USAGE, "'d' is a directory"),
        ("hop-level -o '' --db r.db", USAGE, "unsupported output format"),
        ("hop-level -o x.png --db missing.db", HARNESS, "missing.db: no such database file"),
        ("hop-level -o x.png --db ''", USAGE, "in-memory database"),
        ("hop-level -o x.png --db r.db --run 99", USAGE, "no run with id 99 in r.db"),
        ("hop-level -o x.png --db r.db --window 1 0", USAGE, "--window needs T0 < T1"),
        ("hop-level -o x.png --db r.db --window nan 1", USAGE, "--window needs finite times"),
        ("hop-level -o x.png --db r.db --window 0 inf", USAGE, "--window needs finite times"),
        ("hop-level -o x.png --db r.db --window a b", USAGE, "'a' is not a valid float"),
        ("hop-level -o x.png --db r.db --figure 7", USAGE, "'7' is not one of"),
        ("hop-level -o x.png --db r.db --figure 6 --fig10", USAGE, "--fig10 and --figure 6 disagree"),
        ("hop-level -o x.png --db r.db --figure 8", USAGE, "has a dismount segment"),
        ("hop-level -o /nonexistent/x.png --db r.db", HARNESS, "directory '/nonexistent' does not exist"),
        ("hop-level -o x.png --db r.db --db other.db --run 1", USAGE, "--run names a run of one database"),
    ],
    "render": [
        ("--db r.db", USAGE, "Missing argument 'TRIAL'"),
        ("1 --db r.db", USAGE, "Missing option '-o'"),
        ("99 -o x.png --db r.db", USAGE, "no trial with id 99 in r.db"),
        ("0 -o x.png --db r.db", USAGE, "0 is not a valid id"),
        ("1 -o x.txt --db r.db", USAGE, "unsupported output format '.txt'"),
        ("1 -o d --db r.db", USAGE, "'d' is a directory"),
        ("1 -o '' --db r.db", USAGE, "unsupported output format"),
        ("1 -o x.png --db missing.db", HARNESS, "missing.db: no such database file"),
        ("1 -o x.png --db ''", USAGE, "in-memory database"),
        ("1 -o x.png --db r.db --frames 0", USAGE, "--frames must be at least 1, got 0"),
        ("1 -o x.png --db r.db --frames -5", USAGE, "--frames must be at least 1"),
        ("1 -o x.png --db r.db --frames abc", USAGE, "'abc' is not a valid integer"),
        ("1 -o x.png --db r.db --at nan", USAGE, "--at nan: trial times are finite and >= 0 s"),
        ("1 -o x.png --db r.db --at inf", USAGE, "--at inf"),
        ("1 -o x.png --db r.db --at -1", USAGE, "--at -1"),
        ("1 -o x.png --db r.db --at abc", USAGE, "'abc' is not a time in seconds"),
        ("1 -o x.png --db r.db --size 0x0", USAGE, "frame size 0x0 outside"),
        ("1 -o x.png --db r.db --size abc", USAGE, "'abc' is not WIDTHxHEIGHT"),
        ("1 -o x.png --db r.db --columns 0", USAGE, "--columns must be at least 1"),
        ("1 -o x.png --db r.db --frames 3 --at 0.1", USAGE, "--frames and --at exclude each other"),
        ("1 -o /nonexistent/x.png --db r.db", HARNESS, "directory '/nonexistent' does not exist"),
        ("1 -o r.png --db r.png", USAGE, "is the database being read"),
    ],
    "tune": [
        ("--db n.db", USAGE, "give CASE"),
        ("nope --param x=0:1 --db n.db", USAGE, "unknown case 'nope'"),
        ("'' --param x=0:1 --db n.db", USAGE, "unknown case ''"),
        ("mount-cart --db n.db", USAGE, "nothing to search"),
        ("mount-cart --param hold_kp --db n.db", USAGE, "is not KEY=LO:HI"),
        ("mount-cart --param hold_kp=a:b --db n.db", USAGE, "LO and HI must be numbers"),
        ("mount-cart --param hold_kp=nan:1 --db n.db", USAGE, "LO and HI must be finite"),
        ("mount-cart --param hold_kp=1:inf --db n.db", USAGE, "LO and HI must be finite"),
        ("mount-cart --param hold_kp=1:2:foo --db n.db", USAGE, "the scale must be 'log' or 'int'"),
        ("mount-cart --param zz_m=0:1 --db n.db", USAGE, "has no parameter 'zz_m'"),
        ("mount-cart --param hold_kp=30:300 --candidates -1 --db n.db", USAGE, "--candidates -1"),
        ("mount-cart --param hold_kp=30:300 --candidates abc --db n.db", USAGE, "'abc' is not a valid integer"),
        ("mount-cart --param hold_kp=30:300 --seeds 0 --db n.db", USAGE, "--seeds 0"),
        ("mount-cart --param hold_kp=30:300 --confirm -1 --db n.db", USAGE, "--confirm -1"),
        ("mount-cart --param hold_kp=30:300 --seed -1 --db n.db", USAGE, "-1 is not in the range"),
        ("mount-cart --param hold_kp=30:300 --max-time nan --db n.db", USAGE, "nan is not in the range"),
        ("mount-cart --param hold_kp=30:300 --set nope=1 --db n.db", USAGE, "has no parameter 'nope'"),
        ("mount-cart --param hold_kp=30:300 --set novalue --db n.db", USAGE, "'novalue' is not KEY=VALUE"),
        ("mount-cart --param hold_kp=30:300 --object-file missing.toml --db n.db", USAGE, "missing.toml: no such file"),
        ("mount-cart --param hold_kp=30:300 --object-file banana.toml --db n.db", USAGE, "unknown kind 'banana'"),
        ("mount-cart --param hold_kp=30:300 --object-file '' --db n.db", USAGE, "--object-file '': empty"),
        ("mount-cart --space missing.toml --db n.db", USAGE, "--space missing.toml: no such file"),
        ("mount-cart --space d --db n.db", USAGE, "'d' is a directory"),
        ("mount-cart --space syntax.toml --db n.db", USAGE, "--space syntax.toml: cannot read"),
        ("mount-cart --space empty.toml --db n.db", USAGE, "needs a [params] table"),
        ("mount-cart --space space.toml --db n.db", USAGE, "params.zz must be"),
        ("mount-cart --space '' --db n.db", USAGE, "--space '': empty"),
        ("mount-cart --param hold_kp=30:300 --space space.toml --db n.db", USAGE, "params.zz must be"),
        ("mount-cart --param hold_kp=30:300 --sampler nope --db n.db", USAGE, "'nope' is not one of"),
        ("mount-cart --param hold_kp=30:300 --backend nope --db n.db", USAGE, "unknown backend 'nope'"),
        ("mount-cart --param hold_kp=30:300 --backend '' --db n.db", USAGE, "--backend '': empty"),
        ("mount-cart --param hold_kp=30:300 --study '' --db n.db", USAGE, "--study '': empty"),
        ("mount-cart --param hold_kp=30:300 --storage '' --db n.db", USAGE, "--storage '': empty"),
        ("mount-cart --param hold_kp=30:300 --storage notes.txt --db n.db", USAGE, "is not an Optuna journal file"),
        ("mount-cart --param hold_kp=30:300 --storage r.db --db n.db", USAGE, "is not an Optuna journal file"),
        ("mount-cart --param hold_kp=30:300 --storage d --db n.db", USAGE, "--storage d is a directory"),
        ("mount-cart --param hold_kp=30:300 --storage foo://x --db n.db", USAGE, "study storage foo://x"),
        ("mount-cart --param hold_kp=30:300 --db ''", USAGE, "in-memory database"),
        ("mount-cart --param hold_kp=30:300 --db d", HARNESS, "d is not a pedictl database"),
        ("mount-cart --param hold_kp=30:300 --db foo://x", USAGE, "unknown kind of database 'foo'"),
        ("mount-cart --param hold_kp=30:300 --db /nonexistent/x.db", HARNESS, "directory /nonexistent does not exist"),
        ("mount-cart --param hold_kp=30:300 --executor dask --db n.db", USAGE, "needs --scheduler"),
        ("mount-cart --param hold_kp=30:300 --scheduler tcp://127.0.0.1:1 --db n.db", USAGE,
         "--scheduler goes with --executor dask"),
        ("mount-cart --param hold_kp=30:300 --figure x.png --db n.db", USAGE, "--figure goes with --show STUDY"),
        ("--show nope --db r.db", USAGE, "no study 'nope'"),
        ("--show nope --db missing.db", USAGE, "no study 'nope'"),
        ("--show '' --db r.db", USAGE, "--show '': empty"),
        ("--show x mount-cart --db r.db", USAGE, "--show STUDY reads a study"),
        ("--show x --backend hardware --db r.db", USAGE, "--show STUDY reads a study"),
        ("--show x --jobs 2 --db r.db", USAGE, "--show STUDY reads a study"),
    ],
    "bench": [
        ("--trials 0", USAGE, "0 is not in the range"),
        ("--trials abc", USAGE, "'--trials'"),
        ("--case nope", USAGE, "'nope' is not a case"),
        ("--case ''", USAGE, "'' is not a case"),
        ("--process --campaign nocase.toml", USAGE, "two benchmarks; give one"),
        ("--process --case hop-level --case hop-pitch", USAGE, "take one --case"),
        ("--campaign missing.toml", USAGE, "'missing.toml' does not exist"),
        ("--campaign d", USAGE, "'d' is a directory"),
        ("--campaign ''", USAGE, "File '' does not exist"),
        ("--campaign syntax.toml", USAGE, "syntax.toml: TOML syntax error"),
        ("--campaign empty.toml", USAGE, "empty.toml: no [[cells]]"),
        ("--campaign syntax.toml --jobs 1", USAGE, "1 is not in the range"),
        ("--campaign syntax.toml --cell-trials 0", USAGE, "0 is not in the range"),
        ("--jobs 4", USAGE, "--jobs goes with --campaign FILE"),
        ("--cell-trials 3", USAGE, "--cell-trials goes with --campaign FILE"),
    ],
    "emulate-robot": [
        ("--port -1", USAGE, "-1 is not in the range"),
        ("--port 70000", USAGE, "70000 is not in the range"),
        ("--port abc", USAGE, "'--port'"),
        ("--seed -1", USAGE, "-1 is not in the range"),
        ("--latency-ms nan", USAGE, "'nan' is not a finite number"),
        ("--latency-ms -1", USAGE, "'--latency-ms'"),
        ("--loss 2", USAGE, "'--loss'"),
        ("--loss nan", USAGE, "'nan' is not a finite number"),
        ("--burst nan:10", USAGE, "must be finite numbers"),
        ("--burst 1", USAGE, "'1' is not START_S:DURATION_MS"),
        ("--burst a:b", USAGE, "'a:b' is not START_S:DURATION_MS"),
        ("--burst 1:0", USAGE, "DURATION_MS > 0"),
        ("--tilt-limit-rad nan", USAGE, "'nan' is not a finite number"),
        ("--tilt-limit-rad inf", USAGE, "'--tilt-limit-rad'"),
        ("--tilt-limit-rad -1", USAGE, "'--tilt-limit-rad'"),
        ("--watchdog-ms nan", USAGE, "'nan' is not a finite number"),
        ("--watchdog-ms 0", USAGE, "'--watchdog-ms'"),
        ("--off-after-ms nan", USAGE, "'nan' is not a finite number"),
        ("--off-after-ms 10 --watchdog-ms 20", USAGE, "must be longer than --watchdog-ms"),
        ("--lockstep --rate-hz 100", USAGE, "not with --lockstep"),
        ("--rate-hz nan", USAGE, "'nan' is not a finite number"),
        ("--nice 50", USAGE, "50 is not in the range"),
        ("--solver-iterations 0", USAGE, "0 is not in the range"),
        ("--mass-scale 0", USAGE, "'--mass-scale'"),
        ("--ground-friction nan", USAGE, "'nan' is not a finite number"),
        ("--host no-such-host.invalid --port 0", HARNESS, "cannot listen on udp://no-such-host.invalid:0"),
        ("--host 999.1.1.1 --port 0", HARNESS, "cannot listen on udp://999.1.1.1:0"),
    ],
}


def _write_workspace(root: Path) -> None:
    """The files the rows name: a database of three runs, and bad files of every kind."""
    with Store.open(root / "r.db") as s:
        fill_store(s, n_ticks=20)
    with Store.open(root / "other.db") as s:
        fill_store(s, n_ticks=20)
    import shutil

    shutil.copy(root / "r.db", root / "other.sqlite")
    shutil.copy(root / "r.db", root / "r.png")
    (root / "d").mkdir()
    (root / "notes.txt").write_text("hello = \n")
    (root / "empty.toml").write_text("")
    (root / "syntax.toml").write_text("[[cells]\n")
    (root / "cells5.toml").write_text("cells = 5\n")
    (root / "casetype.toml").write_text('[[cells]]\ncase = 3\ntrials = 1\n')
    (root / "nocase.toml").write_text('[[cells]]\ncases = ["nope"]\ntrials = 1\n')
    (root / "hw.toml").write_text('[[cells]]\ncases = ["hop-level"]\nbackends = ["hardware"]\ntrials = 1\n')
    (root / "mixed.toml").write_text('[[cells]]\ncases = ["hop-level"]\nbackends = ["hardware", "pybullet"]\n'
                                     'trials = 1\n')
    (root / "latin1.toml").write_bytes(b"name = \"caf\xe9\"\n")
    (root / "banana.toml").write_text('kind = "banana"\n')
    (root / "space.toml").write_text("[params]\nzz = 3\n")
    (root / "nomode.csv").write_text("t,x\n0,1\n0.001,2\n")
    (root / "inf.csv").write_text("t,mode,x\n0,DSG,inf\n0.001,DSG,1\n")
    (root / "binary.csv").write_bytes(b"\xff\xfe\x00garbage\x00\n")
    os.mkfifo(root / "fifo")


def _listing(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, set[str]]:
    root = tmp_path_factory.mktemp("bad_inputs")
    _write_workspace(root)
    return root, _listing(root)


class ReachedTheTrials(AssertionError):
    """A bad input that got as far as running trials (it should have been refused before)."""


@pytest.fixture
def no_trials(monkeypatch: pytest.MonkeyPatch) -> None:
    """Whatever a row does, no trial runs: a regression fails at once instead of running a
    campaign, a study or a benchmark (each entry point is looked up when a command runs)."""
    from pedictl.bench import loop, process
    from pedictl.execution import campaign
    from pedictl.tuning import search
    from robots.minitaur import emulator

    def refuse(*_a: object, **_k: object) -> None:
        raise ReachedTheTrials("a bad input reached the trials")

    for module, name in ((campaign, "execute"), (search, "tune"), (loop, "run_bench"),
                         (process, "process_bench"), (process, "campaign_bench")):
        monkeypatch.setattr(module, name, refuse)
    monkeypatch.setattr(emulator.RobotEmulator, "serve", refuse)


def _rows() -> list[tuple[str, str, int, str]]:
    return [(name, *row) for name in sorted(cli.commands) for row in BAD_INPUTS.get(name, [])]


def test_every_command_has_bad_inputs() -> None:
    """A command added to the group without rows here fails: its bad inputs are untested."""
    missing = sorted(set(cli.commands) - {n for n, rows in BAD_INPUTS.items() if rows})
    assert missing == [], f"commands without bad-input rows: {missing}"
    assert set(BAD_INPUTS) <= set(cli.commands), sorted(set(BAD_INPUTS) - set(cli.commands))


def error_line(output: str) -> str:
    """The one error line of ``output``: a line of ours ("Error: ..."), or click's usage form
    (its "Usage:" and "Try ..." lines, then one "Error:" line). Anything else fails."""
    assert "Traceback" not in output, output
    lines = [ln for ln in output.splitlines() if ln.strip()]
    if lines and lines[0].startswith("Usage:"):
        lines = [ln for ln in lines[1:] if not ln.startswith("Try '")]
    assert len(lines) == 1 and lines[0].startswith("Error: "), output
    return lines[0]


@pytest.mark.parametrize("command, args, code, text", _rows(),
                         ids=[f"{n} {a}" for n, a, _, _ in _rows()])
def test_bad_input_is_one_line_with_the_documented_exit_code(
        workspace: tuple[Path, set[str]], monkeypatch: pytest.MonkeyPatch, no_trials: None,
        command: str, args: str, code: int, text: str) -> None:
    root, before = workspace
    monkeypatch.chdir(root)
    monkeypatch.delenv("DISPLAY", raising=False)
    result = CliRunner().invoke(cli, [command, *shlex.split(args)])
    created = _listing(root) - before
    for p in sorted(created, reverse=True):  # one failing row must not change the next ones
        path = root / p
        path.rmdir() if path.is_dir() else path.unlink()
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a traceback would have reached the user
    line = error_line(result.output)
    assert result.exit_code == code, (result.exit_code, line)
    assert text in line, line
    assert created == set(), f"created {sorted(created)}"


# --------------------------------------------------------------------------- the real entry point

ENTRY_ROWS = [
    ("show abc --db r.db", USAGE, "'abc' is not an integer id"),
    ("runs --db d", HARNESS, "it is a directory"),
    ("run nope --db n.db", USAGE, "'nope' is not a case"),
    ("import missing.csv --case hop-level --db n.db", USAGE, "'missing.csv' does not exist"),
]


@pytest.mark.parametrize("args, code, text", ENTRY_ROWS, ids=[a for a, _, _ in ENTRY_ROWS])
def test_the_entry_point_prints_one_line(workspace: tuple[Path, set[str]], args: str, code: int, text: str) -> None:
    root, before = workspace
    out = subprocess.run([sys.executable, "-m", "pedictl", *shlex.split(args)], cwd=root,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == code, out.stderr
    assert text in error_line(out.stderr + out.stdout)
    assert _listing(root) == before


def test_an_unexpected_error_is_one_line_exit_3(tmp_path: Path) -> None:
    """The last resort of the entry point: a bug of ours is still one line (exit 3), and
    PEDICTL_TRACEBACK=1 shows the traceback."""
    script = tmp_path / "boom.py"
    script.write_text(textwrap.dedent("""
        import sys
        import pedictl.cli.main as m
        from pedictl.cli.entry import main

        def boom(**kw):
            raise RuntimeError("a bug\\nsecond line")

        m.cli.commands["runs"].callback = boom
        sys.argv = ["pedictl", "runs"]
        main()
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 3, out.stderr
    assert error_line(out.stderr).startswith("Error: internal error, RuntimeError: a bug (PEDICTL_TRACEBACK=1")
    shown = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120,
                           env={**os.environ, "PEDICTL_TRACEBACK": "1"})
    assert "Traceback" in shown.stderr and "RuntimeError: a bug" in shown.stderr


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="making a device node needs root")
@pytest.mark.parametrize("args", ["report --format md -o NUL", "report --format csv -o NUL", "run hop-level --db NUL",
                                  "trials --db NUL"])
def test_a_device_is_never_replaced_by_a_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, no_trials: None,
                                              args: str) -> None:
    """``-o /dev/null`` or ``--db /dev/null`` (run as root): the device is written to or refused,
    never renamed over (which replaced the machine's /dev/null with a regular file). A null
    device made in tmp_path stands in for it."""
    import stat

    with Store.open(tmp_path / "r.db") as s:
        fill_store(s, n_ticks=20)
    nul = tmp_path / "nul"
    os.mknod(nul, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    monkeypatch.chdir(tmp_path)
    argv = [a.replace("NUL", str(nul)) for a in shlex.split(args)]
    result = CliRunner().invoke(cli, argv + ([] if "--db" in argv else ["--db", "r.db"]))
    assert stat.S_ISCHR(nul.stat().st_mode), "the device was replaced"
    if argv[0] == "report":
        assert result.exit_code == 0, result.output
    else:
        assert result.exit_code == HARNESS and "not a regular file" in error_line(result.output)
