//! Ports on the run's services and the zero-copy send, drain and wait on them, each
//! error naming its service.

use super::*;

/// Publisher and subscriber builders with our queue depth, with errors that name the
/// service.
pub fn publisher<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, T, H>,
    service: &str,
) -> Result<Pub<T, H>, TransportError> {
    factory
        .publisher_builder()
        .max_loaned_samples(2)
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "publisher",
            service: service.into(),
            detail: detail(e),
        })
}

pub fn subscriber<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, T, H>,
    service: &str,
) -> Result<Sub<T, H>, TransportError> {
    subscriber_deep(factory, service, QUEUE_DEPTH)
}

/// A subscriber with its own queue depth (at most the service's).
pub fn subscriber_deep<T: Debug + ZeroCopySend + 'static, H: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, T, H>,
    service: &str,
    depth: usize,
) -> Result<Sub<T, H>, TransportError> {
    factory
        .subscriber_builder()
        .buffer_size(depth)
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "subscriber",
            service: service.into(),
            detail: detail(e),
        })
}

/// Write `value` into loaned shared memory and publish it: no copy through the heap.
pub fn send<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<T>,
    value: T,
    service: &str,
) -> Result<(), TransportError> {
    let err = |d: String| TransportError::Send {
        service: service.into(),
        detail: d,
    };
    crate::alloc_count::in_iceoryx2_publish(|| {
        let sample = publisher.loan_uninit().map_err(|e| err(detail(e)))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| err(detail(e)))
    })?;
    Ok(())
}

/// Publish `value` with the radio header `meta` (broadcast services).
pub fn send_air<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<T, TxMeta>,
    meta: TxMeta,
    value: T,
    service: &str,
) -> Result<(), TransportError> {
    let err = |d: String| TransportError::Send {
        service: service.into(),
        detail: d,
    };
    crate::alloc_count::in_iceoryx2_publish(|| {
        let mut sample = publisher.loan_uninit().map_err(|e| err(detail(e)))?;
        *sample.user_header_mut() = meta;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| err(detail(e)))
    })?;
    Ok(())
}

/// Drain a broadcast subscriber, handing each (header, payload) to `f`.
pub fn drain_air<T: Debug + ZeroCopySend + Copy + 'static>(
    subscriber: &Sub<T, TxMeta>,
    service: &str,
    mut f: impl FnMut(TxMeta, T),
) -> Result<(), TransportError> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) => f(*sample.user_header(), *sample.payload()),
            Ok(None) => return Ok(()),
            Err(e) => {
                return Err(TransportError::Receive {
                    service: service.into(),
                    detail: detail(e),
                });
            }
        }
    }
}

/// The publisher of a slice service: one sample a tick of up to `max_len` elements.
pub fn slice_publisher<T: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<ipc::Service, [T], ()>,
    service: &str,
    max_len: usize,
) -> Result<Pub<[T]>, TransportError> {
    factory
        .publisher_builder()
        .initial_max_slice_len(max_len.max(1))
        .max_loaned_samples(2)
        .create()
        .map_err(|e| TransportError::PortCreation {
            port: "publisher",
            service: service.into(),
            detail: detail(e),
        })
}

/// Publish `items` as one sample (nothing when there are none). A tick's decisions
/// go out this way: a sample per decision costs a publish each in the receiver and a
/// receive each in the plant, which at 256 cars is 65 000 of each on a BSM tick.
pub fn send_slice<T: Debug + ZeroCopySend + Copy + 'static>(
    publisher: &Pub<[T]>,
    items: &[T],
    service: &str,
) -> Result<(), TransportError> {
    if items.is_empty() {
        return Ok(());
    }
    let err = |x: String| TransportError::Send {
        service: service.into(),
        detail: x,
    };
    crate::alloc_count::in_iceoryx2_publish(|| {
        let sample = publisher
            .loan_slice_uninit(items.len())
            .map_err(|e| err(detail(e)))?;
        sample
            .write_from_slice(items)
            .send()
            .map_err(|e| err(detail(e)))
    })?;
    Ok(())
}

/// Drain a slice subscriber, handing each sample's elements to `f`.
pub fn drain_slices<T: Debug + ZeroCopySend + 'static>(
    subscriber: &Sub<[T]>,
    service: &str,
    mut f: impl FnMut(&[T]),
) -> Result<(), TransportError> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) => f(sample.payload()),
            Ok(None) => return Ok(()),
            Err(e) => {
                return Err(TransportError::Receive {
                    service: service.into(),
                    detail: detail(e),
                });
            }
        }
    }
}

/// Receive until a sample satisfies `wanted` and return it (copied out of shared
/// memory), dropping the ones before it; `None` when the queue ran empty first. What
/// follows the sample stays queued.
pub fn receive_first<
    T: Debug + ZeroCopySend + Copy + 'static,
    H: Debug + ZeroCopySend + 'static,
>(
    subscriber: &Sub<T, H>,
    service: &str,
    wanted: impl Fn(&T) -> bool,
) -> Result<Option<T>, TransportError> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) if wanted(sample.payload()) => return Ok(Some(*sample.payload())),
            Ok(Some(_)) => {}
            Ok(None) => return Ok(None),
            Err(e) => {
                return Err(TransportError::Receive {
                    service: service.into(),
                    detail: detail(e),
                });
            }
        }
    }
}

/// Drain a subscriber, handing each payload (copied out of shared memory) to `f`.
pub fn drain<T: Debug + ZeroCopySend + Copy + 'static, H: Debug + ZeroCopySend + 'static>(
    subscriber: &Sub<T, H>,
    service: &str,
    mut f: impl FnMut(T),
) -> Result<(), TransportError> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) => f(*sample.payload()),
            Ok(None) => return Ok(()),
            Err(e) => {
                return Err(TransportError::Receive {
                    service: service.into(),
                    detail: detail(e),
                });
            }
        }
    }
}
