//! Where the records of a run go.

use nalgebra::SVector;

use super::record::{Run, RunEnd, RunHeader, StepRecord};
use crate::SimError;

/// Where the record of a run goes, step by step ([`simulate_into`](crate::run::simulate_into)).
///
/// [`simulate`](crate::run::simulate) collects the record into a [`Run`] ([`Collect`]); a sink that writes each
/// step to disk and keeps only running figures ([`crate::stream::StreamSink`]) runs in
/// memory that does not grow with `T`; [`Discard`] keeps nothing (a Monte Carlo run whose
/// figures are tallied on the way, [`crate::Prepared::run_into`]).
pub trait RecordSink<const N: usize, const M: usize, const P: usize> {
    /// Before the first step.
    ///
    /// # Errors
    /// The sink's own (e.g. [`SimError::Io`] when a file cannot be created).
    fn begin(&mut self, header: &RunHeader<N, M>) -> Result<(), SimError>;

    /// One step: its record, the state the controller was given (`Some` exactly when
    /// [`RunHeader::measured`]), and the forecast it was given (`H` values, element 0 the
    /// measurement).
    ///
    /// # Errors
    /// The sink's own; the run ends with it.
    fn step(
        &mut self,
        record: StepRecord<N, M, P>,
        measured: Option<&SVector<f64, N>>,
        forecast: &[SVector<f64, P>],
    ) -> Result<(), SimError>;

    /// After the last step.
    ///
    /// # Errors
    /// The sink's own.
    fn end(&mut self, end: &RunEnd<N>) -> Result<(), SimError>;
}

/// A sink that keeps nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Discard;

impl<const N: usize, const M: usize, const P: usize> RecordSink<N, M, P> for Discard {
    fn begin(&mut self, _: &RunHeader<N, M>) -> Result<(), SimError> {
        Ok(())
    }

    fn step(
        &mut self,
        _: StepRecord<N, M, P>,
        _: Option<&SVector<f64, N>>,
        _: &[SVector<f64, P>],
    ) -> Result<(), SimError> {
        Ok(())
    }

    fn end(&mut self, _: &RunEnd<N>) -> Result<(), SimError> {
        Ok(())
    }
}

/// The sink of [`simulate`](crate::run::simulate): the whole record in memory, allocated at [`RecordSink::begin`]
/// for `T` steps (so the loop does not allocate).
#[derive(Debug, Clone)]
pub struct Collect<const N: usize, const M: usize, const P: usize> {
    header: Option<RunHeader<N, M>>,
    steps: Vec<StepRecord<N, M, P>>,
    measured: Vec<SVector<f64, N>>,
    forecasts: Vec<SVector<f64, P>>,
    end: Option<RunEnd<N>>,
}

impl<const N: usize, const M: usize, const P: usize> Default for Collect<N, M, P> {
    fn default() -> Self {
        Self {
            header: None,
            steps: Vec::new(),
            measured: Vec::new(),
            forecasts: Vec::new(),
            end: None,
        }
    }
}

impl<const N: usize, const M: usize, const P: usize> Collect<N, M, P> {
    /// The collected run; `None` before the run has ended ([`RecordSink::end`]).
    pub fn into_run(self) -> Option<Run<N, M, P>> {
        Some(Run::from_parts(
            self.header?,
            self.steps,
            self.measured,
            self.forecasts,
            self.end?,
        ))
    }
}

impl<const N: usize, const M: usize, const P: usize> RecordSink<N, M, P> for Collect<N, M, P> {
    fn begin(&mut self, header: &RunHeader<N, M>) -> Result<(), SimError> {
        // `simulate_into` has checked that `T H` does not overflow.
        let t = header.steps;
        self.steps = Vec::with_capacity(t);
        self.measured = Vec::with_capacity(if header.measured { t } else { 0 });
        self.forecasts = Vec::with_capacity(t.saturating_mul(header.horizon));
        self.header = Some(header.clone());
        self.end = None;
        Ok(())
    }

    fn step(
        &mut self,
        record: StepRecord<N, M, P>,
        measured: Option<&SVector<f64, N>>,
        forecast: &[SVector<f64, P>],
    ) -> Result<(), SimError> {
        self.steps.push(record);
        if let Some(y) = measured {
            self.measured.push(*y);
        }
        self.forecasts.extend_from_slice(forecast);
        Ok(())
    }

    fn end(&mut self, end: &RunEnd<N>) -> Result<(), SimError> {
        self.end = Some(end.clone());
        Ok(())
    }
}
