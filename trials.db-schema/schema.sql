-- pedictl trial database schema (SQLite), generated from the models in
-- pedictl/store/writer.py.
-- Regenerate with:
--   python -c 'from pedictl.store.writer import schema_sql; print(schema_sql(), end="")' \
--       > trials.db-schema/schema.sql
-- A migrated database also holds Alembic's alembic_version table (one row: the revision
-- id, prefixed pedictl_). Times are unix seconds [s]; enums are stored by value.

CREATE TABLE runs (
	id INTEGER NOT NULL,
	command TEXT NOT NULL,
	"case" VARCHAR(200) NOT NULL,
	backend VARCHAR(50) NOT NULL,
	seed BIGINT NOT NULL,
	n_trials INTEGER NOT NULL,
	config JSON NOT NULL,
	config_hash VARCHAR(64) NOT NULL,
	versions JSON NOT NULL,
	git_commit VARCHAR(64),
	host VARCHAR(255) NOT NULL,
	started_at FLOAT NOT NULL,
	ended_at FLOAT,
	status VARCHAR(16) NOT NULL,
	pid INTEGER,
	heartbeat_at FLOAT,
	CONSTRAINT pk_runs PRIMARY KEY (id),
	CONSTRAINT ck_runs_run_status CHECK (status IN ('running', 'completed', 'interrupted', 'failed'))
);

CREATE TABLE trials (
	id INTEGER NOT NULL,
	run_id INTEGER NOT NULL,
	"case" VARCHAR(200) NOT NULL,
	backend VARCHAR(50) NOT NULL,
	idx INTEGER NOT NULL,
	seed BIGINT NOT NULL,
	outcome VARCHAR(16) NOT NULL,
	reason TEXT NOT NULL,
	started_at FLOAT NOT NULL,
	duration_s FLOAT NOT NULL,
	sim_time_s FLOAT NOT NULL,
	params JSON NOT NULL,
	n_ticks INTEGER NOT NULL,
	cell INTEGER DEFAULT 0 NOT NULL,
	config_hash VARCHAR(64),
	CONSTRAINT pk_trials PRIMARY KEY (id),
	CONSTRAINT uq_trials_run_id_idx UNIQUE (run_id, idx),
	CONSTRAINT fk_trials_run_id_runs FOREIGN KEY(run_id) REFERENCES runs (id) ON DELETE CASCADE,
	CONSTRAINT ck_trials_outcome CHECK (outcome IN ('success', 'failure', 'truncated', 'error'))
);

CREATE INDEX ix_trials_case_backend_outcome ON trials ("case", backend, outcome);

CREATE INDEX ix_trials_case_config_hash_seed_idx ON trials ("case", config_hash, seed, idx);

CREATE TABLE metrics (
	trial_id INTEGER NOT NULL,
	name VARCHAR(200) NOT NULL,
	value FLOAT,
	CONSTRAINT pk_metrics PRIMARY KEY (trial_id, name),
	CONSTRAINT fk_metrics_trial_id_trials FOREIGN KEY(trial_id) REFERENCES trials (id) ON DELETE CASCADE
);

CREATE INDEX ix_metrics_name ON metrics (name);

CREATE TABLE predictions (
	trial_id INTEGER NOT NULL,
	seq INTEGER NOT NULL,
	name VARCHAR(200) NOT NULL,
	t_s FLOAT NOT NULL,
	quantity VARCHAR(200) NOT NULL,
	unit VARCHAR(50) NOT NULL,
	predicted FLOAT,
	actual FLOAT,
	segment INTEGER,
	CONSTRAINT pk_predictions PRIMARY KEY (trial_id, seq),
	CONSTRAINT fk_predictions_trial_id_trials FOREIGN KEY(trial_id) REFERENCES trials (id) ON DELETE CASCADE
);

CREATE TABLE segments (
	trial_id INTEGER NOT NULL,
	seq INTEGER NOT NULL,
	name VARCHAR(100) NOT NULL,
	behavior VARCHAR(100) NOT NULL,
	t0_s FLOAT,
	t1_s FLOAT,
	outcome VARCHAR(16) NOT NULL,
	reason TEXT NOT NULL,
	CONSTRAINT pk_segments PRIMARY KEY (trial_id, seq),
	CONSTRAINT ck_segments_segment_outcome CHECK (outcome IN ('success', 'failure', 'truncated', 'error', 'not_reached')),
	CONSTRAINT fk_segments_trial_id_trials FOREIGN KEY(trial_id) REFERENCES trials (id) ON DELETE CASCADE
);

CREATE TABLE trajectories (
	trial_id INTEGER NOT NULL,
	codec VARCHAR(32) NOT NULL,
	n_ticks INTEGER NOT NULL,
	channels JSON NOT NULL,
	data BLOB NOT NULL,
	CONSTRAINT pk_trajectories PRIMARY KEY (trial_id),
	CONSTRAINT fk_trajectories_trial_id_trials FOREIGN KEY(trial_id) REFERENCES trials (id) ON DELETE CASCADE
);

CREATE TABLE transitions (
	trial_id INTEGER NOT NULL,
	seq INTEGER NOT NULL,
	t_s FLOAT NOT NULL,
	src VARCHAR(100) NOT NULL,
	dst VARCHAR(100) NOT NULL,
	guard VARCHAR(100) NOT NULL,
	state JSON NOT NULL,
	segment INTEGER,
	CONSTRAINT pk_transitions PRIMARY KEY (trial_id, seq),
	CONSTRAINT fk_transitions_trial_id_trials FOREIGN KEY(trial_id) REFERENCES trials (id) ON DELETE CASCADE
);
